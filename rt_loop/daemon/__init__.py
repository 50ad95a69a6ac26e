"""The loop daemon: clock, state machine, the companion and its link, spool, recorder, real-time setup.

It sits above ``hw_drivers`` and the law layer (``rt_loop.law``); the learner talks to it only over the wire.
"""
