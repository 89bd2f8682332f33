"""sympy (and mpmath, which it brings), or an ImportError that says which extra brings them.

sympy is the analysis engine's, not the env's: it comes with ``pip install 'sph4-env[analysis]'`` (and with torch).
The analysis modules import it from here so that a core install fails with that sentence, not a bare
``No module named 'sympy'``.
"""

try:
    import mpmath
    import sympy
except ImportError as err:  # pragma: no cover - the core install's path (tests/test_packaging.py runs it)
    raise ImportError("sph4_env.analysis needs sympy, which the package's analysis extra installs: "
                      "pip install 'sph4-env[analysis]'", name="sympy") from err

__all__ = ["mpmath", "sympy"]
