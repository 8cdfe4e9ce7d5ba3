"""The runtime: what touches sockets and the wall clock — UDP transports, the pacing server, the
`quadsitl sim` command line, a simulator process for tests."""
