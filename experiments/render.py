"""`piper-jax render --run DIR --out FILE.gif|mp4`: one deterministic episode of the first run
member's last checkpoint, replayed with mujoco.Renderer on the host."""

from __future__ import annotations

import os

import jax
import numpy as np

from experiments.errors import UsageError


def _renderer(model, height: int, width: int):
    import mujoco

    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as err:
        gl = os.environ.get("MUJOCO_GL", "(unset)")
        raise UsageError(
            f"no OpenGL context for rendering (MUJOCO_GL={gl}: {type(err).__name__}: {err}); "
            "set MUJOCO_GL=egl on a GPU machine or MUJOCO_GL=osmesa with libosmesa6 installed"
        ) from None


def run(out_dir: str, path: str, member: int = 0, seed: int = 0, size: int = 320) -> int:
    import mujoco

    from experiments.evaluate_run import load_latest

    ext = os.path.splitext(path)[1].lower()
    if ext not in (".gif", ".mp4"):
        raise UsageError(f"--out must end in .gif or .mp4, got {path!r}")
    trainer, state, record, _ = load_latest(out_dir)
    if not 0 <= member < len(record["members"]):
        raise UsageError(f"--member must be in [0, {len(record['members'])})")
    env = trainer.env
    one = jax.tree.map(lambda x: x[member], state)
    episode = jax.jit(lambda s, k: trainer.episode(s, k, deterministic=True, record_physics=True))
    _, (qpos, mocap) = episode(one, jax.random.PRNGKey(seed))
    qpos, mocap = np.asarray(qpos), np.asarray(mocap)
    model = env.mj_model
    data = mujoco.MjData(model)
    renderer = _renderer(model, size, size)
    camera = mujoco.MjvCamera()
    low, high = np.asarray(env.subgoal_low[:3]), np.asarray(env.subgoal_high[:3])
    camera.lookat[:] = (low + high) / 2  # look at the middle of the subgoal box
    camera.distance = 1.6 * float(np.max(high - low)) + 0.3
    camera.azimuth, camera.elevation = 180.0, -60.0
    frames = []
    for t in range(qpos.shape[0]):
        data.qpos[:] = qpos[t]
        if model.nmocap:
            data.mocap_pos[:] = mocap[t]
        mujoco.mj_forward(model, data)
        renderer.update_scene(data, camera)
        frames.append(renderer.render().copy())
    _write(frames, path, fps=round(1.0 / env.dt))
    print(f"wrote {path} ({len(frames)} frames)")
    return 0


def _write(frames: list[np.ndarray], path: str, fps: int) -> None:
    if path.lower().endswith(".gif"):
        try:
            from PIL import Image
        except ImportError:
            raise UsageError("writing .gif needs Pillow (pip install 'piper-jax[plot]')") from None

        images = [Image.fromarray(f) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=1000 // fps, loop=0)
        return
    try:
        import imageio.v3 as iio
    except ImportError:
        raise UsageError(
            "writing .mp4 needs imageio[ffmpeg] (pip install 'imageio[ffmpeg]'); "
            "use a .gif path instead"
        ) from None
    iio.imwrite(path, np.stack(frames), fps=fps)
