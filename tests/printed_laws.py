"""The laws as the paper prints them, for the tests that show what is wrong with them (they are not
the package's: the FMUs carry only the corrected laws of :mod:`dipole_fmu.core`)."""
import math

from dipole_fmu.core.unicycle import dipole_output


def printed_u2_eq12(x, y, theta, k, u1):
    """The literal printed (12), which does not regulate h."""
    phi = math.atan2(y, x)
    r2 = x * x + y * y
    d = 3.0 * math.cos(2.0 * phi - theta) + math.cos(theta)
    return (2.0 * k * dipole_output(x, y, theta) / d
            - 6.0 * u1 * (x * math.sin(theta) - y * math.cos(theta)) * math.cos(2.0 * phi - theta) / (r2 * d))


def printed_u2_eq13(x, y, theta, k, u1):
    """The literal upper branch of the printed (13) (it does not regulate h either)."""
    phi = math.atan2(y, x)
    r2 = x * x + y * y
    d = 3.0 * math.cos(2.0 * phi - theta) + math.cos(theta)
    num = (2.0 * k * dipole_output(x, y, theta)
           - 6.0 * u1 / r2 * (x * math.sin(theta) - y * math.cos(theta)) * math.cos(2.0 * phi - theta))
    return num / (r2 * d)


def printed_u2_eq17b(x1, x2, x3, k, u1):
    """The printed upper branch of (17b), for any u1 (the corrected law agrees with it off the band)."""
    return -k * x3 / x1 - (x3 - x2 * x1) / (x1 * x1) * u1
