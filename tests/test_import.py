import subprocess
import sys


def test_import_toolkit_stays_light():
    code = ("import sys, toolkit, toolkit.morphogenesis, toolkit.io, toolkit.cli.main,"
            " toolkit.stimset.build, toolkit.experiment, toolkit.inference.study, toolkit.demo,"
            " toolkit.inference.fragments, toolkit.inference.informativeness,"
            " toolkit.inference.bayes, toolkit.inference.behaviour, toolkit.inference.report;"
            "heavy = [m for m in ('moderngl', 'psychopy', 'pyglet', 'dask', 'distributed',"
            " 'matplotlib', 'cv2')"
            " if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
