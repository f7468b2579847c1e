"""The environment stays headless and lean: OpenCV is the headless build, MAVProxy comes without its GUI packages."""

from __future__ import annotations

import importlib.metadata as metadata
from pathlib import Path

import cv2
import pytest
from packaging.version import Version
from programs import script


def test_cv2_is_the_headless_build():
    assert metadata.packages_distributions().get("cv2") == ["opencv-python-headless"]
    gui = [
        line.split(":", 1)[1].strip()
        for line in cv2.getBuildInformation().splitlines()
        if line.strip().startswith("GUI:")
    ]
    assert gui == ["NONE"]  # no Qt/GTK highgui: nothing links libGL


@pytest.mark.parametrize("name", ["opencv-python", "opencv-contrib-python", "vtk", "wxPython"])
def test_no_gui_package_is_installed(name):
    with pytest.raises(metadata.PackageNotFoundError):
        metadata.distribution(name)


def test_mavproxy_router_is_installed():
    assert Path(script("mavproxy.py")).is_file()  # beside this interpreter, whether or not its venv is active
    assert Version(metadata.version("MAVProxy")) < Version("1.8.75")  # 1.8.75 requires opencv-python and vtk
