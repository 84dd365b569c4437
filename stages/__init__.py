"""Pipeline stages: each turns a :class:`~stages.state.MeshState` plus its config
section into a new state.  Open3D, pymeshlab and file I/O live here, never in ``dde/``."""
