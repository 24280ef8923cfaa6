"""tools/vcan-vm's choice between native vcan and User-Mode Linux, and where its UML fallback
takes its packages from. No root, no VM: `ip`, `modprobe`, `id` and `apt-get` are fakes on
PATH, the apt files and /sys are temporary directories (docs/vcan.md)."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tools" / "vcan-vm"
BASH = shutil.which("bash") or "/bin/bash"
UP = ("5: vcan0: <NOARP,UP,LOWER_UP> mtu 72 qdisc noqueue state UNKNOWN mode DEFAULT "
      "group default qlen 1000\n    link/can")
DOWN = ("5: vcan0: <NOARP> mtu 72 qdisc noop state DOWN mode DEFAULT group default "
        "qlen 1000\n    link/can")
SUDO = "sudo modprobe vcan && sudo ip link add dev vcan0 type vcan && sudo ip link set up vcan0"


class Box:
    """A sandbox for one run of the script: fake tools, apt files, /sys, VCAN_VM_HOME."""

    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.bin = tmp / "bin"
        self.log = tmp / "calls.log"
        self.apt = tmp / "apt"
        self.sys = tmp / "sys"
        self.home = tmp / "home"
        self.os_release = tmp / "os-release"
        for d in (self.bin, self.apt / "sources.list.d", self.sys / "module", self.home):
            d.mkdir(parents=True)
        self.os_release.write_text('ID=debian\nVERSION_CODENAME=bookworm\n')
        self.log.write_text("")
        self.uid(0)
        self.modprobe(ok=False)
        self.ip(show=None)

    def fake(self, name: str, body: str) -> None:
        path = self.bin / name
        path.write_text(f"#!/bin/sh\necho \"{name} $*\" >> {shlex.quote(str(self.log))}\n{body}\n")
        path.chmod(0o755)

    def uid(self, uid: int) -> None:
        self.fake("id", f'[ "$1" = -u ] && {{ echo {uid}; exit 0; }}\nexit 1')

    def modprobe(self, ok: bool) -> None:
        self.fake("modprobe", f"exit {0 if ok else 1}")

    def ip(self, show: str | None, add_ok: bool = True, up_ok: bool = True) -> None:
        shown = f"printf '%s\\n' {shlex.quote(show)}; exit 0" if show else (
            'echo \'Device "vcan0" does not exist.\' >&2; exit 1')
        denied = "echo 'RTNETLINK answers: Operation not permitted' >&2; exit 2"
        self.fake("ip", f"""case "$*" in
  "link show vcan0") {shown} ;;
  "link add dev vcan0 type vcan") {"exit 0" if add_ok else denied} ;;
  "link set up vcan0") {"exit 0" if up_ok else denied} ;;
esac
exit 3""")

    def calls(self) -> list[str]:
        return self.log.read_text().splitlines()

    def run(self, *args: str, path: str | None = None, **env: str):
        e = {k: v for k, v in os.environ.items() if not k.startswith("VCAN_VM_")}
        e.update(PATH=path or f"{self.bin}:{os.environ.get('PATH', '/usr/bin:/bin')}",
                 VCAN_VM_APT_ETC=str(self.apt), VCAN_VM_SYSFS=str(self.sys),
                 VCAN_VM_HOME=str(self.home), VCAN_VM_OS_RELEASE=str(self.os_release))
        e.update(env)
        return subprocess.run([BASH, str(SCRIPT), *args], env=e, capture_output=True,
                              text=True, timeout=60, stdin=subprocess.DEVNULL)


@pytest.fixture
def box(tmp_path: Path) -> Box:
    return Box(tmp_path)


def which(box: Box, **env: str) -> str:
    r = box.run("--which", **env)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


# ------------------------------------------------------------------ native or UML


def test_auto_picks_native_when_vcan0_is_up_and_runs_the_command_itself(box: Box):
    box.ip(show=UP)
    assert which(box) == "native: vcan0 is up"
    marker = box.tmp / "ran"
    r = box.run("sh", "-c", f"echo here > {marker}; exit 7")
    assert r.returncode == 7, r.stderr
    assert marker.read_text() == "here\n"
    assert not [c for c in box.calls() if c.startswith(("ip link add", "ip link set"))]


def test_auto_picks_uml_when_modprobe_fails_and_there_is_no_vcan0(box: Box):
    assert which(box).startswith("uml: the kernel has no vcan")
    r = box.run("true")  # the UML path; not set up in this VCAN_VM_HOME, so nothing boots
    assert r.returncode == 125
    assert "not set up; run 'tools/vcan-vm --setup' first" in r.stderr
    assert "ip link show vcan0" in box.calls()


def test_auto_picks_native_when_the_vcan_module_is_loaded(box: Box):
    (box.sys / "module" / "vcan").mkdir()
    assert which(box) == "native: the kernel has vcan; vcan0 will be created"


def test_auto_picks_native_when_modprobe_vcan_works_and_creates_vcan0_as_root(box: Box):
    box.modprobe(ok=True)
    assert which(box) == "native: the kernel has vcan; vcan0 will be created"
    assert not [c for c in box.calls() if c.startswith("ip link add")]  # --which changes nothing
    r = box.run("true")
    assert r.returncode == 0, r.stderr
    calls = box.calls()
    assert "modprobe -q vcan" in calls
    assert calls.index("ip link add dev vcan0 type vcan") < calls.index("ip link set up vcan0")


def test_a_down_vcan0_is_brought_up(box: Box):
    box.ip(show=DOWN)
    assert which(box) == "native: vcan0 exists but is down; it will be brought up"
    assert box.run("true").returncode == 0
    assert "ip link set up vcan0" in box.calls()


def test_not_root_and_no_vcan0_says_in_one_line_what_to_run_with_sudo(box: Box):
    box.uid(1000)
    box.modprobe(ok=True)
    box.ip(show=None, add_ok=False)
    assert which(box).endswith("(needs root or CAP_NET_ADMIN)")
    marker = box.tmp / "ran"
    r = box.run("touch", str(marker))
    assert r.returncode == 125
    assert r.stderr.splitlines() == [
        f"vcan-vm: vcan0 is absent and making it needs root: run '{SUDO}' "
        "(or set VCAN_VM_MODE=uml)"]
    assert not marker.exists()


def test_root_that_cannot_make_vcan0_falls_back_to_uml_unless_native_is_forced(box: Box):
    box.modprobe(ok=True)
    box.ip(show=None, add_ok=False)  # a container without CAP_NET_ADMIN
    r = box.run("true")
    assert r.returncode == 125
    assert "could not bring up vcan0: RTNETLINK answers: Operation not permitted" in r.stderr
    assert "using User-Mode Linux instead" in r.stderr
    assert "not set up" in r.stderr
    r = box.run("true", VCAN_VM_MODE="native")
    assert r.returncode == 125
    assert "User-Mode Linux" not in r.stderr and "not set up" not in r.stderr


def test_vcan_vm_mode_forces_the_choice(box: Box):
    box.ip(show=UP)
    assert which(box, VCAN_VM_MODE="uml") == "uml: VCAN_VM_MODE=uml"
    assert box.run("true", VCAN_VM_MODE="uml").returncode == 125  # UML, not set up here
    box.ip(show=None)
    assert which(box).startswith("uml:")
    assert which(box, VCAN_VM_MODE="native").startswith("native: VCAN_VM_MODE=native")
    assert which(box, VCAN_VM_MODE="auto").startswith("uml:")
    r = box.run("--which", VCAN_VM_MODE="kvm")
    assert r.returncode == 2
    assert "VCAN_VM_MODE must be auto, native or uml" in r.stderr


def test_setup_in_native_mode_installs_only_can_utils(box: Box):
    box.ip(show=UP)
    made = 'c="$(dirname "$0")/candump"; printf \'#!/bin/sh\\n\' > "$c"; chmod +x "$c"'
    box.fake("apt-get", f'case "$*" in *install*) {made} ;; esac\nexit 0')
    for tool in ("dirname", "head", "awk", "sed"):
        (box.bin / tool).symlink_to(shutil.which(tool))
    r = box.run("--setup", path=str(box.bin))  # no candump on this PATH
    assert r.returncode == 0, r.stderr
    installs = [c for c in box.calls() if c.startswith("apt-get") and " install " in c]
    assert len(installs) == 1 and installs[0].split()[-1] == "can-utils"
    assert "native vcan (vcan0 is up)" in r.stdout
    box.log.write_text("")
    assert box.run("--setup", path=str(box.bin)).returncode == 0  # candump there: no apt
    assert not [c for c in box.calls() if c.startswith("apt-get")]


# ------------------------------------------------------------------ the fallback's apt source


def source(box: Box, **env: str) -> str:
    r = box.run("--print-source", **env)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


def test_one_line_sources_give_the_debian_archive_with_suite_unstable(box: Box):
    (box.apt / "sources.list").write_text(
        "# the machine's mirror\n"
        "deb-src http://src.example/debian bookworm main\n"
        "deb http://security.example/debian-security bookworm-security main\n")
    d = box.apt / "sources.list.d"
    (d / "a-vendor.list").write_text(
        "deb [signed-by=/k.gpg] https://vendor.example/apt stable main\n")
    (d / "debian.list").write_text(
        "deb [arch=amd64 signed-by=/usr/share/keyrings/debian-archive-keyring.gpg] "
        "http://mirror.example/debian/ bookworm main contrib  # inline comment\n"
        "deb http://mirror.example/debian bookworm-updates main\n")
    (d / "old.list.disabled").write_text("deb http://old.example/debian bookworm main\n")
    assert source(box) == "http://mirror.example/debian unstable main"


def test_deb822_sources_give_the_debian_archive_with_suite_unstable(box: Box):
    (box.apt / "sources.list.d" / "debian.sources").write_text(
        "Types: deb\n"
        "# a comment\n"
        "URIs: http://proxy.example:3142/debian-security\n"
        "Suites: bookworm-security\n"
        "Components: main\n"
        "\n"
        "Types: deb\n"
        "URIs: http://off.example/debian\n"
        "Suites: bookworm\n"
        "Components: main\n"
        "Enabled: no\n"
        "\n"
        "Types: deb deb-src\n"
        "# http://snapshot.example/archive/debian/20250520T000000Z\n"
        "URIs: http://proxy.example:3142/debian http://second.example/debian\n"
        "Suites: bookworm bookworm-updates\n"
        "Components: main non-free-firmware\n"
        "Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg\n")
    (box.apt / "sources.list.d" / "x.sources.disabled-by-admin").write_text(
        "Types: deb\nURIs: http://x.example/debian\nSuites: bookworm\nComponents: main\n")
    assert source(box) == "http://proxy.example:3142/debian unstable main"


def test_a_source_on_the_releases_codename_wins_over_an_earlier_plain_suite(box: Box):
    (box.apt / "sources.list").write_text("deb http://vendor.example/apt stable main\n")
    (box.apt / "sources.list.d" / "debian.sources").write_text(
        "Types: deb\nURIs: file:/srv/mirror/debian\nSuites: bookworm\nComponents: main\n")
    assert source(box) == "file:/srv/mirror/debian unstable main"


def test_the_signed_by_file_is_carried_over_when_sourced(box: Box, tmp_path: Path):
    key = tmp_path / "archive.gpg"
    key.write_text("")
    (box.apt / "sources.list.d" / "debian.sources").write_text(
        f"Types: deb\nURIs: http://m.example/debian\nSuites: bookworm\nComponents: main\n"
        f"Signed-By: {key}\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith("VCAN_VM_")}
    env.update(VCAN_VM_APT_ETC=str(box.apt), VCAN_VM_OS_RELEASE=str(box.os_release))
    out = subprocess.run(  # sourcing defines the functions and runs nothing
        [BASH, "-c", f'. {shlex.quote(str(SCRIPT))} && resolve_source && '
         'echo "$SRC_URI|$SRC_SUITE|$SRC_COMPONENTS|$SRC_SIGNED_BY"'],
        env=env, capture_output=True, text=True, timeout=60, check=True).stdout
    assert out == f"http://m.example/debian|unstable|main|{key}\n"


def test_vcan_vm_apt_source_overrides_the_machines_sources(box: Box):
    (box.apt / "sources.list").write_text("deb http://mirror.example/debian bookworm main\n")
    given = "http://my.mirror/debian unstable main"
    assert source(box, VCAN_VM_APT_SOURCE=given) == given
    assert source(box, VCAN_VM_APT_SOURCE="http://my.mirror/debian/") == given
    assert source(box, VCAN_VM_APT_SOURCE="deb [signed-by=/k.gpg] http://my.mirror/debian sid"
                  ) == "http://my.mirror/debian sid main"


def test_no_debian_source_at_all_says_what_to_set(box: Box):
    r = box.run("--print-source")
    assert r.returncode == 2
    assert len(r.stderr.splitlines()) == 1 and "VCAN_VM_APT_SOURCE=" in r.stderr


def test_a_source_without_unstable_gives_one_line_and_exit_2(box: Box, tmp_path: Path):
    mirror = tmp_path / "mirror"
    (mirror / "dists" / "bookworm").mkdir(parents=True)
    (mirror / "dists" / "bookworm" / "Release").write_text("Suite: stable\n")
    uri = f"file://{mirror}"
    (box.apt / "sources.list").write_text(f"deb {uri} bookworm main\n")
    r = box.run("--check-source")
    assert r.returncode == 2
    assert r.stderr.splitlines() == [
        f"vcan-vm: {uri} has no 'unstable' suite; set VCAN_VM_APT_SOURCE=\"<uri> unstable main\" "
        "to a Debian mirror that has it"]
    (mirror / "dists" / "unstable").mkdir()
    (mirror / "dists" / "unstable" / "Release").write_text("Suite: unstable\n")
    r = box.run("--check-source")
    assert r.returncode == 0, r.stderr
    assert r.stdout == f"{uri} unstable main\n"


def test_the_script_names_no_package_mirror():
    text = SCRIPT.read_text()
    assert not re.search(r"[a-z]+://", text)
    assert "debian.org" not in text
