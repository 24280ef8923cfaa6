"""The plant side: joints (rigid-body or MuJoCo), the rack of drive nodes, the in-process wire."""

from hal_hil.compiled import guard

guard()  # before any module that may be compiled: a stale build never runs
