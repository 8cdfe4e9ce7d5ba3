"""MAVLink plumbing without I/O: endpoint URLs, the per-link protocol core, the .tlog writer, and the
thin asyncio UDP adapter that moves its bytes."""
