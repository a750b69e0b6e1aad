import remus_jax as rj
from remus_jax.cli import main


def vehicle_from_params(p, rudder=None):
    """A package vehicle with the totals `p` (a dict as in tests/reference.py)."""
    return rj.Vehicle.from_totals(rudder=rudder or rj.nominal_rudder(), **p)


def run_cli(capsys, *argv):
    """`remus-jax ARGV` in this process: (exit status, stdout, stderr)."""
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def assert_one_line_error(rc, err, needle):
    """Exit status 2 and one line on stderr naming what is wrong, no traceback."""
    assert rc == 2
    assert err.startswith("remus-jax: error: ") and err.count("\n") == 1, err
    assert needle in err and "Traceback" not in err
