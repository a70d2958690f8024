"""Write jaxik's shipped humanoid clip (src/jaxik/robots/humanoid.bvh): the humanoid's
skeleton (`jaxik.humanoid`, without limits: BVH has none) moving smoothly through four
random in-limit key poses of the limited humanoid, 40 frames at 30 fps, its pelvis
walking forward along +z. Run: python experiments/humanoid_clip.py"""

import pathlib

import jax
import jax.numpy as jnp
import numpy as np

import jaxik as jk

jax.config.update("jax_enable_x64", True)
limited, free = jk.humanoid(), jk.humanoid(limits=False)
keys = [jk.random_pose(jax.random.key(20261218 + i), limited) * 0.6 for i in range(4)]
pairs = zip(keys[:-1], keys[1:], strict=True)
frames = [jk.interpolate(limited, a, b, frames=14)[:-1] for a, b in pairs]
q = jnp.concatenate(frames + [keys[-1][None]])
assert bool(jax.vmap(lambda x: jk.within_limits(limited, x))(q).all())
flat = np.stack([np.asarray(free.to_flat(x)) for x in q])
root = np.asarray(free.offsets[0]) + np.outer(np.arange(len(q)), [0.0, 0.0, 0.02])
out = pathlib.Path(jk.HUMANOID_BVH)
jk.write_bvh(out, free, flat, root=root, frame_time=1 / 30)
print(f"wrote {out} ({len(q)} frames)")
