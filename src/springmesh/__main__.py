from springmesh.cli import entry

entry()
