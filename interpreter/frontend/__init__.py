"""The front end: from a parsed document to a validated scenario and its event graph.

Owns the lowering of the syntax tree to the model's JSON form (`lower`), units and dimensions
(`units`), the typed scenario model (`model/`), name resolution and loading (`load`), files a
scenario may read (`opm_state`), the plugin registry seen by the model (`plugins`,
`plugin_docs`), the static event graph (`graph`) and the check pipeline shared by the CLI and
the language server (`session`). Imports `mis.grammar` and the pure-Python plugin catalogue;
never numpy, the runner or the language server, so checking a file stays fast.
"""
