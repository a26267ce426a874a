# MuJoCo picks its GL backend when it is first imported: choose it (EGL on a GPU, OSMesa on the
# CPU) before any test module imports mujoco directly.
import ist.render  # noqa: F401
