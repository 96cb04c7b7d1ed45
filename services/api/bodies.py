"""JSON request bodies read by ``millsim.documents.parse_json``, the reader every other door uses, instead of
``json.loads``: so a REST body has the same bounds (nesting, number length, duplicate keys) and a refusal is
one 422 line naming the field, never a RecursionError's 500 or an undocumented 400."""

from fastapi import HTTPException, Request, status
from fastapi.routing import APIRoute

from millsim.documents import parse_json
from millsim.errors import MillsimError


class DocumentRequest(Request):
    """A request whose ``json()`` is ``millsim.documents.parse_json``."""

    async def json(self):
        if not hasattr(self, "_json"):
            body = await self.body()
            try:
                self._json = parse_json(body, "body")
            except MillsimError as exc:
                raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(exc)) from None
        return self._json


class DocumentRoute(APIRoute):
    """A route that reads its JSON body with ``DocumentRequest``."""

    def get_route_handler(self):
        handler = super().get_route_handler()

        async def route(request: Request):
            return await handler(DocumentRequest(request.scope, request.receive))

        return route
