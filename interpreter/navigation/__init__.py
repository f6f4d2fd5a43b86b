"""Navigation: the covariance and sample layers that a run carries besides the nominal.

Owns the linear covariance layer and measurement planning (`covariance`: ERRAN), the
generalized (actual-vs-assumed) covariance (`generalized`, STEAP ch. 8), one simulated actual
world against the filter (`simulation`: SIMUL) and the navigation of released probes
(`probes`). The numbers themselves (filters, partials, measurement models) are stdlib's.
"""
