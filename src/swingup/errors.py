"""User-facing errors: each message names the problem and what to change."""


class ConfigError(ValueError):
    """Invalid user input (parameter, shape, preset, config key...)."""
