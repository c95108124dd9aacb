"""PersistBench example plugins: a tracker (``nearest``) and a detector (``csv_cars``).

This package has no hooks of its own: it is a *plugin package*. Its one entry point
(``[project.entry-points.persistbench] example = "persistbench_example"`` in pyproject.toml) makes
PersistBench register every module of it that defines ``@hookimpl`` functions, under the module's name
(:func:`framework.plugins.plugin_modules`), so a new plugin here is one new file.
"""
