"""Oracles that ask an LMM server over HTTP: the shared chat base
(``oracle``), its transport with retries, tolerant reply reading, and the
two protocols (``openai``, ``ollama``)."""
