"""gridbench: a pluggable benchmark suite that compares path planners on grid maps.

Importing it registers the gymnasium id ``gridbench/GridNav-v0`` (by name: ``gridbench.rl.env``
is imported only when the env is made) and does nothing else. Without gymnasium (it comes with
the ``learn`` extra) there is nothing to register. Without ``import gridbench``, name the module
in the id: ``gymnasium.make("gridbench:gridbench/GridNav-v0")`` (gymnasium 1.x loads no plugins
by entry point; that form imports gridbench first).
"""

__version__ = "0.1.0"

#: The gymnasium id of the paper's MDP (``gridbench.rl.env.GridNavEnv``).
ENV_ID = "gridbench/GridNav-v0"


def _register_env() -> None:
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:
        return
    if ENV_ID not in registry:
        register(
            id=ENV_ID,
            entry_point="gridbench.rl.env:GridNavEnv",
            vector_entry_point="gridbench.rl.vector_env:GridNavVectorEnv",
        )


_register_env()
