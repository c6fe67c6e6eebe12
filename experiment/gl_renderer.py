"""A moderngl renderer for stick figures: anti-aliased thick bones and joint dots, boxes, text.

Everything is drawn as round-capped segments in one instanced draw call: a bone is a segment, a
joint dot a zero-length segment, a box four thin segments. The fragment shader turns the distance
to the segment into coverage over one pixel, which anti-aliases every edge at any thickness.
Coordinates are window pixels, origin top left.
"""
from __future__ import annotations

import moderngl
import numpy as np

_SEGMENT_VS = """
#version 330
uniform vec2 viewport;
in vec2 corner;                 // (-1..1, -1..1) of the quad
in vec4 ends;                   // x0 y0 x1 y1 in pixels
in float radius;
in vec4 colour;
out vec2 pix;
flat out vec4 seg;
flat out float rad;
flat out vec4 col;
void main() {
    vec2 a = ends.xy, b = ends.zw;
    vec2 d = b - a;
    float len = length(d);
    vec2 u = len > 1e-6 ? d / len : vec2(1.0, 0.0);
    vec2 n = vec2(-u.y, u.x);
    float r = radius + 1.0;     // one pixel of margin for the anti-aliased edge
    vec2 centre = (a + b) * 0.5;
    pix = centre + u * corner.x * (len * 0.5 + r) + n * corner.y * r;
    seg = ends; rad = radius; col = colour;
    gl_Position = vec4(pix.x / viewport.x * 2.0 - 1.0, 1.0 - pix.y / viewport.y * 2.0, 0.0, 1.0);
}
"""

_SEGMENT_FS = """
#version 330
in vec2 pix;
flat in vec4 seg;
flat in float rad;
flat in vec4 col;
out vec4 frag;
void main() {
    vec2 a = seg.xy, b = seg.zw;
    vec2 ab = b - a;
    float t = clamp(dot(pix - a, ab) / max(dot(ab, ab), 1e-6), 0.0, 1.0);
    float dist = length(pix - (a + t * ab));
    float cover = clamp(rad - dist + 0.5, 0.0, 1.0);
    if (cover <= 0.0) discard;
    frag = vec4(col.rgb, col.a * cover);
}
"""

_TEXT_VS = """
#version 330
uniform vec2 viewport;
uniform vec4 rect;              // x y w h in pixels
in vec2 corner;
out vec2 uv;
void main() {
    vec2 p = rect.xy + (corner * 0.5 + 0.5) * rect.zw;
    uv = vec2(corner.x * 0.5 + 0.5, corner.y * 0.5 + 0.5);
    gl_Position = vec4(p.x / viewport.x * 2.0 - 1.0, 1.0 - p.y / viewport.y * 2.0, 0.0, 1.0);
}
"""

_TEXT_FS = """
#version 330
uniform sampler2D tex;
in vec2 uv;
out vec4 frag;
void main() { frag = texture(tex, uv); }
"""

MAX_SEGMENTS = 4096


class Renderer:
    """Draws segments and text into the current framebuffer of a moderngl context."""

    def __init__(self, ctx: moderngl.Context, size: tuple[int, int]):
        self.ctx = ctx
        self.size = size
        ctx.enable(moderngl.BLEND)
        ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        self.seg_prog = ctx.program(vertex_shader=_SEGMENT_VS, fragment_shader=_SEGMENT_FS)
        self.text_prog = ctx.program(vertex_shader=_TEXT_VS, fragment_shader=_TEXT_FS)
        for prog in (self.seg_prog, self.text_prog):
            prog["viewport"].value = size
        quad = np.array([-1, -1, 1, -1, -1, 1, 1, 1], dtype="f4")
        self.quad = ctx.buffer(quad.tobytes())
        self.instances = ctx.buffer(reserve=MAX_SEGMENTS * 9 * 4, dynamic=True)
        self.seg_vao = ctx.vertex_array(self.seg_prog, [(self.quad, "2f", "corner"),
                                                        (self.instances, "4f 1f 4f/i", "ends", "radius", "colour")])
        self.text_vao = ctx.vertex_array(self.text_prog, [(self.quad, "2f", "corner")])
        self._textures: dict[str, moderngl.Texture] = {}

    def clear(self, rgb) -> None:
        self.ctx.clear(*rgb, 1.0)

    def segments(self, data: np.ndarray) -> None:
        """Draw (n, 9) float32 segments: x0 y0 x1 y1 radius r g b a (pixels, colours 0-1)."""
        n = len(data)
        if n == 0:
            return
        if n > MAX_SEGMENTS:
            raise ValueError(f"{n} segments in one frame; the renderer holds {MAX_SEGMENTS}")
        self.instances.write(np.ascontiguousarray(data, dtype="f4").tobytes())
        self.seg_vao.render(moderngl.TRIANGLE_STRIP, vertices=4, instances=n)

    def texture(self, key: str, rgba: np.ndarray) -> moderngl.Texture:
        """A texture made once per key from an (h, w, 4) uint8 image (flipped to GL's row order)."""
        if key not in self._textures:
            h, w = rgba.shape[:2]
            tex = self.ctx.texture((w, h), 4, np.ascontiguousarray(rgba[::-1]).tobytes())
            tex.filter = moderngl.NEAREST, moderngl.NEAREST  # one texel per pixel: no stroke blurred or lost
            self._textures[key] = tex
        return self._textures[key]

    def image(self, key: str, rgba: np.ndarray, centre: tuple[float, float]) -> None:
        tex = self.texture(key, rgba)
        w, h = tex.size
        # on whole pixels: at a half-pixel offset every row and column would fall between two texels
        left, top = round(centre[0] - w / 2), round(centre[1] - h / 2)
        self.text_prog["rect"].value = (left, top + h, w, -h)
        tex.use(0)
        self.text_vao.render(moderngl.TRIANGLE_STRIP, vertices=4)

    def read(self) -> np.ndarray:
        """(h, w, 3) uint8 of the framebuffer just drawn (top row first)."""
        w, h = self.size
        data = self.ctx.fbo.read(components=3) if self.ctx.fbo is not None else self.ctx.screen.read(components=3)
        return np.frombuffer(data, dtype=np.uint8).reshape(h, w, 3)[::-1]


def box_segments(centres: np.ndarray, cell: tuple[float, float], width: float, rgba) -> np.ndarray:
    """Outline segments of a box around each centre, (4 n, 9)."""
    hw, hh = cell[0] / 2 - width, cell[1] / 2 - width
    corners = np.array([[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]])
    out = []
    for c in centres:
        p = c + corners
        for k in range(4):
            out.append([*p[k], *p[(k + 1) % 4], width / 2, *rgba])
    return np.array(out, dtype="f4")


def cross_segments(centre, size: float, width: float, rgba) -> np.ndarray:
    x, y = centre
    return np.array([[x - size, y, x + size, y, width / 2, *rgba], [x, y - size, x, y + size, width / 2, *rgba]],
                    dtype="f4")
