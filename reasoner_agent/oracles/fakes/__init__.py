"""Stand-ins for an LMM: the ``scripted`` oracle (answers from a script) and
a scripted LMM server on loopback speaking the real HTTP protocols
(``server``, ``replies``)."""
