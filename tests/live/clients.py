"""WebSocket clients of the live server tests (tests/live): bounded in time, on 127.0.0.1."""

from __future__ import annotations

import json


def burst(port: int, pcm: bytes, n: int) -> list[str]:
    """``n`` clients connecting at once, each sending ``pcm``: "served" or "refused" (1013) each."""
    import asyncio

    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    async def one() -> str:
        try:
            async with connect(f"ws://127.0.0.1:{port}/ws", open_timeout=20, close_timeout=5) as ws:
                for a in range(0, len(pcm), 1280):
                    await ws.send(pcm[a:a + 1280])
                await ws.send(json.dumps({"end": True}))
                while not json.loads(await ws.recv()).get("end"):
                    pass
                return "served"
        except ConnectionClosed as exc:
            return "refused" if exc.rcvd is not None and exc.rcvd.code == 1013 else f"closed {exc.rcvd}"

    async def all_at_once():
        return await asyncio.wait_for(asyncio.gather(*[one() for _ in range(n)]), timeout=120)

    return asyncio.run(all_at_once())
