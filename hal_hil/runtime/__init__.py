"""The seed's upper half: interpretable code, the interpreter scheduler, on-monitors, THEN code.

``code`` (the instruction set, plain data, a disassembler), ``expressions`` (evaluating the
expression trees instructions carry), ``scheduler`` (process records, the run queue, SPROUT,
TERMINATE, WAIT, WAIT_ENABLE, RUN_ENABLE, DISABLE, as the seed's SAIL), ``interpreter`` (runs one
process until it waits or terminates), ``monitors`` (software on-monitors), ``program`` (all of
it over a ``MotionRuntime``: servo level at each SYNC, interpreter level between).
"""
