"""The run: walks the event graph in time order through the propagators and the event handlers.

Owns the executor (`execute`: a scenario and a mode in, records out), the runner (`runner`),
the run context and its vehicles (`context`), progress display (`progress`) and one handler
per event kind (`handlers/`). Reads the front end's scenario and graph; calls navigation for
the covariance and sample layers; emits records to recorders and never formats output.
"""
