"""Re-reasoning from recordings: the method again on recorded frames, grasps compared.

:mod:`.recorded` reads what a recording holds, :mod:`.compare` sets each new
grasp against the recorded one, :mod:`.report` writes the results, and
:mod:`.run` is the command (``oracle-grasp rereason``).
"""
