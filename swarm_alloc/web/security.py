"""Who may talk to the console: a random access token, the Host header, and cross-site request checks.

No I/O here: :func:`refusal` looks at one request's method, path, query token, headers and cookies and says why
it must be refused (or None). The rules:

- **Token.** Every request carries the session's random token: ``?token=…`` in the URL the station prints, the
  ``swarm_console`` cookie the page sets after the first load (``HttpOnly``, ``SameSite=Strict``), or the
  ``X-Console-Token`` header the page's scripts send. Compared in constant time. Missing or wrong → 403.
- **Host.** The ``Host`` header must name the address the console is bound to (or ``localhost`` on loopback),
  so a hostile page cannot reach it through DNS rebinding. Bound to every interface (``0.0.0.0``), any Host with
  the right port is taken, and the ``Origin`` of a state change must then equal that Host.
- **Cross-site.** A state-changing request (anything but GET/HEAD, and the websocket handshake) must carry the
  token in the ``X-Console-Token`` *header* — a cross-site form or ``fetch`` cannot set it without a CORS
  preflight, which the console never grants — and, when the browser sends them, an ``Origin`` equal to the
  console's own and ``Sec-Fetch-Site: same-origin``.
"""

from __future__ import annotations

import hmac
import secrets
from collections.abc import Mapping
from dataclasses import dataclass

#: the cookie the page keeps the token in after the first load
COOKIE = "swarm_console"
#: the header the page's scripts send the token in
HEADER = "X-Console-Token"
SAFE_METHODS = frozenset({"GET", "HEAD"})


def new_token() -> str:
    """A fresh access token: 32 random bytes, URL-safe base64 (43 characters)."""
    return secrets.token_urlsafe(32)


@dataclass(frozen=True)
class Guard:
    """The console's access rules for ``token`` and the address ``host``:``port`` it is bound to."""

    token: str
    host: str
    port: int

    @property
    def wildcard(self) -> bool:
        """Bound to every interface (0.0.0.0 or ::): any Host may be right, so the token alone decides."""
        return self.host in ("0.0.0.0", "::", "")

    def allowed_hosts(self, request_host: str = "") -> frozenset[str]:
        if self.wildcard:
            return frozenset({request_host.lower()}) if request_host.endswith(f":{self.port}") else frozenset()
        names = {self.host}
        if self.host in ("127.0.0.1", "::1", "localhost"):
            names |= {"127.0.0.1", "localhost", "[::1]"}
        if ":" in self.host and not self.host.startswith("["):
            names.add(f"[{self.host}]")
        return frozenset(f"{name}:{self.port}" for name in names)

    def origin(self) -> str:
        """The console's own origin, as printed (127.0.0.1 for a wildcard bind)."""
        host = "127.0.0.1" if self.wildcard else self.host
        return f"http://{self._netloc(host)}:{self.port}"

    @staticmethod
    def _netloc(host: str) -> str:
        return f"[{host}]" if ":" in host and not host.startswith("[") else host

    def token_ok(self, candidate: str | None) -> bool:
        return candidate is not None and hmac.compare_digest(candidate.encode(), self.token.encode())

    def refusal(
        self,
        method: str,
        query_token: str | None,
        headers: Mapping[str, str],
        cookies: Mapping[str, str],
        *,
        websocket: bool = False,
    ) -> str | None:
        """Why this request must be refused with 403, or None if it may go on.

        ``headers`` must be case-insensitive (aiohttp's ``CIMultiDict`` is).
        """
        host = headers.get("Host", "")
        allowed = self.allowed_hosts(host)
        if host.lower() not in allowed:
            return f"Host {host!r} is not this console's address"
        header_token = headers.get(HEADER)
        changing = method.upper() not in SAFE_METHODS or websocket
        if changing:
            origin = headers.get("Origin")
            if origin is not None and origin.lower() not in {f"http://{h}" for h in allowed}:
                return f"cross-site request from {origin!r}"
            site = headers.get("Sec-Fetch-Site")
            if site is not None and site not in ("same-origin", "none"):
                return f"cross-site request (Sec-Fetch-Site: {site})"
            if websocket:
                # browsers cannot set headers on a websocket handshake: the token comes in the URL or cookie,
                # and the Origin check above is what stops cross-site websocket hijacking
                if origin is None:
                    return "websocket handshake without Origin"
                if not (self.token_ok(query_token) or self.token_ok(cookies.get(COOKIE))):
                    return "missing or wrong access token"
                return None
            if not self.token_ok(header_token):
                return f"state-changing request without the {HEADER} header"
            return None
        if self.token_ok(query_token) or self.token_ok(header_token) or self.token_ok(cookies.get(COOKIE)):
            return None
        return "missing or wrong access token"
