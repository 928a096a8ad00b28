"""Schemathesis hooks: what the service's document means by its image parts, for the pytest
tests and for ``schemathesis run`` alike
(``SCHEMATHESIS_HOOKS=tests.support.schemathesis_hooks`` loads this module and so registers
them).

OpenAPI 3.0 can say that a multipart part is a file (``format: binary``) and which media
types it takes (``encoding.contentType``), not that its bytes must be a JPEG or PNG; so
schema-valid positive cases get real JPEG and PNG files. ``schemathesis run`` does not
register the media types as strategies: its coverage phase (4.32) would then fill every
other required field of the form with ``""`` and call that a valid example.
"""

from __future__ import annotations

import base64
import io

import schemathesis
from hypothesis import strategies as st
from PIL import Image

SIZES = (("JPEG", (32, 24)), ("PNG", (16, 12)), ("JPEG", (64, 48)))


def _files() -> list[bytes]:
    files = []
    for fmt, (w, h) in SIZES:
        buf = io.BytesIO()
        Image.new("RGB", (w, h), (30 * w % 255, 90, 160)).save(buf, format=fmt)
        files.append(buf.getvalue())
    return files


FILES = _files()
MAGIC = (b"\xff\xd8\xff", b"\x89PNG")


def register_images(media_types: bool = False) -> None:
    """The contract's ``image-base64`` strings and multipart ``binary`` parts are real JPEG
    and PNG files; with ``media_types`` the parts' ``image/jpeg`` and ``image/png``
    encodings are drawn from them too (the Python tests' negative mode then mutates
    something other than a file's bytes, which no schema can violate)."""
    schemathesis.openapi.format(
        "image-base64", st.sampled_from([base64.b64encode(f).decode() for f in FILES])
    )
    schemathesis.openapi.format("binary", st.sampled_from(FILES))
    if media_types:
        for media, kind in (("image/jpeg", "JPEG"), ("image/png", "PNG")):
            ours = [f for f, (k, _) in zip(FILES, SIZES, strict=True) if k == kind]
            schemathesis.openapi.media_type(media, st.sampled_from(ours))


@schemathesis.hook
def map_case(context, case):
    """A positive multipart case whose file part is not an image (schemathesis draws some
    binary values from its own pool) gets a real image there: the part is one by contract."""
    positive = case.meta is None or case.meta.generation.mode.value == "positive"
    if positive and isinstance(case.body, dict):
        for name, value in list(case.body.items()):
            data = getattr(value, "data", value)
            if isinstance(data, bytes | bytearray) and not data.startswith(MAGIC):
                case.body[name] = FILES[len(data) % len(FILES)]
    return case


register_images()
