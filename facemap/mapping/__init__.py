"""The patent's mapping (US 6,016,148): detect features, fit the reference wireframe, register, move the nodes.

Modules: ``detect`` (backend choice), ``detect_classic`` (Haar + projections),
``detect_mesh`` (BlazeFace + Face Mesh), ``models`` (fetching them),
``mesh_ibug`` (468 -> 68 correspondence), ``features`` (landmark geometry),
``affine`` (shift + scale fit), ``crop`` (the 200 x 200 crops), ``composite``
(the reference face), ``registration`` and ``_spline_solver`` (Szeliski &
Coughlan), ``fitting`` (the whole pipeline: :func:`fitting.fit`).
"""
