"""EnvSpy: stands in for an env to show which of its attributes a controller reads when it is built."""

# the plant's truth and the episode's internals: a controller designer knows none of them
FORBIDDEN = ("plant", "task", "episode_task", "episode_spec", "_episode", "_block", "_draw", "_keys")


class EnvSpy:
    """Stands in for env and env.unwrapped; records every attribute read, and fails on a forbidden one."""

    def __init__(self, env, forbidden=FORBIDDEN):
        object.__setattr__(self, "_env", env)
        object.__setattr__(self, "_forbidden", tuple(forbidden))
        object.__setattr__(self, "read", [])

    @property
    def unwrapped(self):
        return self

    def __getattr__(self, name):
        self.read.append(name)
        if name in self._forbidden:
            raise AssertionError(f"controller read {name}")
        return getattr(self._env.unwrapped, name)
