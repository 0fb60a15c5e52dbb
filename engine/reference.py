"""Published reference data, copied with their sources so tests and reports can measure
against experiment and exact solutions rather than against our own runs."""
import math

# Dam break, Koshizuka & Oka (1996), "Moving-particle semi-implicit method for fragmentation of
# incompressible fluid", Nucl. Sci. Eng. 123, 421-434: a column L wide and 2L high released at
# t = 0 against the left wall. Surge front Z = x/L against T = t·sqrt(2g/L). Digitised values as
# shipped by PySPH (pysph/examples/db_exp_data.py, ko_data).
KO_T = (0.0, 0.381, 0.769, 1.153, 1.537, 1.935, 2.323, 2.719, 3.096)
KO_Z = (1.000, 1.111, 1.252, 1.505, 1.892, 2.241, 2.615, 3.003, 3.624)


def ritter_front_bound(T):
    """Ritter (1892) frictionless dry-bed front Z = 1 + 2T (front speed 2·sqrt(g H0)), for the
    2:1 column above with T = t·sqrt(2g/L). A real or simulated front stays behind it."""
    return 1.0 + 2.0 * T


def dam_break_time_scale(column_width, g=9.81):
    """T per second of simulated time: sqrt(2 g / L)."""
    return math.sqrt(2.0 * g / column_width)
