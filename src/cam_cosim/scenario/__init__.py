"""The scenario: a TOML file (or an SSP) read into a checked, frozen description.

``schema`` (every key, its type, default and meaning: the one table the parser, the docs
and the commented example follow), ``inherit`` (``extends``: a file on top of another),
``parse`` (TOML to :class:`~cam_cosim.scenario.system.System`, every problem collected),
``system`` (the description as frozen data), ``variables`` (FMU variables and names),
``links`` (resolved connections and the order they impose), ``resolve`` (the description
checked against the FMUs), ``load`` (parse and resolve in one pass), ``paper`` (the
``[paper]`` table), ``toml_writer`` (the one TOML writer), ``ssp`` (SSP 1.0 in and out).
"""
