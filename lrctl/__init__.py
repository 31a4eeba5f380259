"""lrctl: numbers for the stability proof of a carrier-UAV / bi-rotor-platform system.

The package follows the data flow of the paper *Towards multi-body multi-rotors for long
reach manipulation*:

``scenario`` (typed TOML) -> ``model`` -> ``reference`` / ``flatness`` -> ``control`` ->
``observer`` -> ``simulation`` -> ``stability`` -> ``report``, with ``cli`` on top.
"""

__version__ = "0.1.0"
