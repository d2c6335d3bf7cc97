"""gridbench: a pluggable benchmark suite that compares path planners on grid maps."""

import sys

__version__ = "0.1.0"

#: The gymnasium id of the paper's MDP (``gridbench.env.GridNavEnv``).
ENV_ID = "gridbench/GridNav-v0"


def _register_env() -> None:
    """Register ``ENV_ID`` with gymnasium (by name: nothing of gridbench.env is imported)."""
    from gymnasium.envs.registration import register, registry

    if ENV_ID not in registry:
        register(
            id=ENV_ID,
            entry_point="gridbench.env:GridNavEnv",
            vector_entry_point="gridbench.vector_env:GridNavVectorEnv",
        )


class _RegisterWhenImported:
    """Registers the env the moment gymnasium is imported, so that ``import gridbench`` stays
    ~1 ms instead of ~150 ms (gymnasium and numpy) and works where gymnasium is not installed.

    A one-shot ``sys.meta_path`` finder: asked for ``gymnasium``, it removes itself, lets the
    normal finders find it, and runs ``_register_env`` right after gymnasium's own import.
    """

    def find_spec(self, fullname: str, path: object = None, target: object = None) -> object:
        if fullname != "gymnasium":
            return None
        import importlib.util

        if self in sys.meta_path:
            sys.meta_path.remove(self)
        spec = importlib.util.find_spec(fullname)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        loader = spec.loader
        run_module = loader.exec_module

        def exec_module(module: object) -> None:
            run_module(module)
            _register_env()

        loader.exec_module = exec_module  # this spec's own loader object, nothing shared
        return spec


if "gymnasium" in sys.modules:
    _register_env()
elif not any(isinstance(f, _RegisterWhenImported) for f in sys.meta_path):
    sys.meta_path.insert(0, _RegisterWhenImported())
