"""The law layer: compile a LawSpec into packed arrays, the numba tick kernel, its features, batch and replay.

It imports only ``protocol`` and ``sim_plant``; the daemon, the DAQ back ends and the learner build on it.
"""
