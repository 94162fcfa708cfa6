"""Rasterising the embedded homes with moderngl on EGL: RGB, z-depth and instance ids in one pass.

On a CPU machine EGL runs on Mesa's llvmpipe; the same code runs on a GPU. One GL context per
process; framebuffers are cached per image size.
"""

from __future__ import annotations

import numpy as np

from ..geometry import CV_TO_GL, gl_projection, invert_pose
from .objects import Part

_VERT = """
#version 330
uniform mat4 mvp;
uniform mat4 view;
in vec3 in_pos;
in vec3 in_normal;
in vec2 in_uv;
in float in_layer;
in int in_inst;
out vec3 v_normal;
out vec2 v_uv;
out float v_layer;
out float v_depth;
flat out int v_inst;
void main() {
    gl_Position = mvp * vec4(in_pos, 1.0);
    v_depth = -(view * vec4(in_pos, 1.0)).z;
    v_normal = in_normal;
    v_uv = in_uv;
    v_layer = in_layer;
    v_inst = in_inst;
}
"""

_FRAG = """
#version 330
uniform sampler2DArray tex;
in vec3 v_normal;
in vec2 v_uv;
in float v_layer;
in float v_depth;
flat in int v_inst;
layout(location = 0) out vec4 out_color;
layout(location = 1) out int out_inst;
layout(location = 2) out float out_depth;
void main() {
    vec3 albedo = texture(tex, vec3(v_uv, v_layer)).rgb;
    vec3 light = normalize(vec3(0.35, 0.8, 0.5));
    float shade = 0.55 + 0.3 * max(dot(v_normal, light), 0.0) + 0.15 * abs(v_normal.x);
    out_color = vec4(albedo * shade, 1.0);
    out_inst = v_inst;
    out_depth = v_depth;
}
"""

# 6 faces of a unit box: (axis of the normal, sign), corner order gives outward-facing triangles
_FACES = [(0, -1), (0, 1), (1, -1), (1, 1), (2, -1), (2, 1)]


def box_vertices(parts: list[Part], instances: list[int]) -> np.ndarray:
    """Interleaved triangle vertices (pos3, normal3, uv2, layer1 as float32; instance as int32)."""
    rows = []
    for p, inst in zip(parts, instances):
        lo, hi = p.lo, p.hi
        for axis, sign in _FACES:
            u_ax, v_ax = [a for a in range(3) if a != axis]
            c = hi[axis] if sign > 0 else lo[axis]
            quad = []
            for du, dv in ((0, 0), (1, 0), (1, 1), (0, 1)):
                pt = np.empty(3)
                pt[axis] = c
                pt[u_ax] = hi[u_ax] if du else lo[u_ax]
                pt[v_ax] = hi[v_ax] if dv else lo[v_ax]
                if p.fit:
                    uv = (float(du), 1.0 - float(dv))
                else:
                    uv = (pt[u_ax] / p.uv_scale, pt[v_ax] / p.uv_scale)
                quad.append((pt, uv))
            n = np.zeros(3)
            n[axis] = sign
            # orientation does not matter (no culling); two triangles per face
            for i in (0, 1, 2, 0, 2, 3):
                pt, uv = quad[i]
                rows.append((*pt, *n, *uv, float(p.layer), inst))
    arr = np.array(rows, dtype=np.float64)
    out = np.empty(len(rows), dtype=[("f", np.float32, 9), ("i", np.int32)])
    out["f"] = arr[:, :9]
    out["i"] = arr[:, 9].astype(np.int32)
    return out


class SceneRenderer:
    """Renders one scene's boxes at any camera (OpenCV c2w pose, intrinsics K, image size)."""

    _ctx = None

    @classmethod
    def context(cls):
        if cls._ctx is None:
            import moderngl

            try:
                cls._ctx = moderngl.create_context(standalone=True, backend="egl")
            except Exception as e:  # no EGL driver: say which Debian packages provide it
                raise RuntimeError("could not create an EGL OpenGL context for the embedded simulator "
                                   f"({e}); install Mesa's EGL: apt-get install libegl1 libgl1-mesa-dri") from e
        return cls._ctx

    def __init__(self, parts: list[Part], instances: list[int], textures: np.ndarray, near=0.02, far=50.0):
        ctx = self.context()
        self.near, self.far = near, far
        self.prog = ctx.program(vertex_shader=_VERT, fragment_shader=_FRAG)
        verts = box_vertices(parts, instances)
        self.vbo = ctx.buffer(verts.tobytes())
        self.vao = ctx.vertex_array(self.prog, [(self.vbo, "3f 3f 2f 1f 1i", "in_pos", "in_normal", "in_uv",
                                                 "in_layer", "in_inst")])
        self.vertex_count = len(verts)
        self.vertices_per_part = 36
        t = textures.shape[1]
        self.tex = ctx.texture_array((t, t, len(textures)), 3, np.ascontiguousarray(textures).tobytes())
        self.tex.build_mipmaps()
        import moderngl

        self.tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        self.tex.repeat_x = self.tex.repeat_y = True
        self._fbos: dict[tuple[int, int], tuple] = {}

    def _fbo(self, w: int, h: int):
        if (w, h) not in self._fbos:
            ctx = self.context()
            color = ctx.renderbuffer((w, h), 4)
            inst = ctx.renderbuffer((w, h), 1, dtype="i4")
            depth = ctx.renderbuffer((w, h), 1, dtype="f4")
            zbuf = ctx.depth_renderbuffer((w, h))
            fbo = ctx.framebuffer(color_attachments=[color, inst, depth], depth_attachment=zbuf)
            self._fbos[(w, h)] = (fbo, color, inst, depth)
        return self._fbos[(w, h)]

    def render(self, pose_c2w: np.ndarray, K: np.ndarray, width: int, height: int,
               parts: list[int] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """RGB uint8 (H, W, 3), z-depth float32 (H, W, 0 where nothing), instance int32 (H, W).

        ``parts`` restricts drawing to those part indices (e.g. one object alone, for occlusion tests).
        """
        import moderngl

        ctx = self.context()
        fbo, *_ = self._fbo(width, height)
        view = CV_TO_GL @ invert_pose(pose_c2w)
        proj = gl_projection(K, width, height, self.near, self.far)
        self.prog["mvp"].write((proj @ view).T.astype("f4").tobytes())
        self.prog["view"].write(view.T.astype("f4").tobytes())
        fbo.use()
        ctx.enable(moderngl.DEPTH_TEST)
        fbo.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
        self.tex.use(0)
        if parts is None:
            self.vao.render(moderngl.TRIANGLES)
        else:
            for i in parts:
                self.vao.render(moderngl.TRIANGLES, vertices=self.vertices_per_part, first=i * self.vertices_per_part)
        rgb = np.frombuffer(fbo.read(components=3, attachment=0), np.uint8).reshape(height, width, 3)[::-1]
        inst = np.frombuffer(fbo.read(components=1, attachment=1, dtype="i4"), np.int32).reshape(height, width)[::-1]
        depth = np.frombuffer(fbo.read(components=1, attachment=2, dtype="f4"), np.float32).reshape(height, width)[::-1]
        return np.ascontiguousarray(rgb), np.ascontiguousarray(depth), np.ascontiguousarray(inst)

    def release(self) -> None:
        for fbo, *bufs in self._fbos.values():
            fbo.release()
            for b in bufs:
                b.release()
        self._fbos.clear()
        for obj in (self.vao, self.vbo, self.tex, self.prog):
            obj.release()
