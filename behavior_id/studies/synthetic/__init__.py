"""The synthetic studies: truth from the motion models or a vehicle model, no traffic.

:mod:`.paper_stage1` and :mod:`.paper_stage2` reproduce the paper's two stages; both run
:mod:`.study_loop`. :mod:`.asymmetry` compares left and right lane changes on stage 1 cells,
:mod:`.mmae_vs_imm` the MMAE bank with an IMM on both stages' cells.
"""
