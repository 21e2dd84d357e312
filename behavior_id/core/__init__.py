"""Pure math of the testbed: motion models, Kalman steps, the MMAE bank, detection metrics.

Arrays in, arrays out. Nothing here imports gymnasium or highway_env.
"""
