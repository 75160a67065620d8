"""Write the OpenAPI document deterministically: ``python -m app.openapi_dump openapi/openapi.json``."""

from __future__ import annotations

import json
import sys
from typing import Any

__all__ = ["spec", "render", "main"]


def spec() -> dict[str, Any]:
    """The OpenAPI document of the application with default settings (the environment is ignored)."""
    from app.main import create_app
    from app.settings import Settings

    settings = Settings.model_construct(**{k: f.default for k, f in Settings.model_fields.items()})
    return create_app(settings).openapi()


def render() -> str:
    """The document as text: sorted keys, indent 2, trailing newline."""
    return json.dumps(spec(), sort_keys=True, indent=2, ensure_ascii=False) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write to the path given, or to stdout."""
    args = sys.argv[1:] if argv is None else argv
    text = render()
    if not args or args[0] == "-":
        sys.stdout.write(text)
    else:
        with open(args[0], "w", encoding="utf-8") as fh:
            fh.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
