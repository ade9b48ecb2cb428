"""The documentation builds with warnings as errors, every tutorial executes, and a real browser
renders the site.

The build (fixture `docs_build`, `make docs` from scratch) imports every module for the API pages,
so a broken docstring or reference fails here; it also executes the tutorials (myst-nb), which
are checked in the build's notebook cache, so each notebook runs once per test session. The
tests that use the build are in this one file so that a parallel run (`make test`, one file per
worker) builds it once.
"""
import base64
import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import nbformat
import pytest
from jupyter_cache import get_cache

from conftest import DOCS, HTML, NOTEBOOK_CACHE, ROOT

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
TUTORIALS = sorted((ROOT / "tutorials").glob("*.ipynb"))


def test_docs_build_without_warnings(docs_build):
    assert docs_build.returncode == 0, docs_build.stdout + docs_build.stderr
    assert (HTML / "index.html").is_file()


def test_every_module_and_sub_command_has_a_page(docs_build):
    import pkgutil

    import rbc_ngs
    from rbc_ngs.cli import COMMANDS

    assert docs_build.returncode == 0, docs_build.stderr
    modules = [m.name for m in pkgutil.walk_packages(rbc_ngs.__path__, "rbc_ngs.")]
    missing = [m for m in modules if not (HTML / "api" / f"{m}.html").is_file()]
    assert not missing, missing
    cli_page = (HTML / "cli.html").read_text()
    for name in COMMANDS:
        assert f'id="rbc-ngs-{name}"' in cli_page, name  # a section per sub-command


@pytest.mark.parametrize("path", TUTORIALS, ids=[p.name for p in TUTORIALS])
def test_tutorial_executes(path, docs_build):
    """Quick settings inside each notebook keep it short."""
    cache = get_cache(NOTEBOOK_CACHE)
    try:  # only a notebook that ran without error is cached (by the hash of its code cells)
        record = cache.match_cache_notebook(nbformat.read(path, as_version=4))
    except KeyError:
        try:
            traceback = cache.get_project_record(str(DOCS / "tutorials" / path.name)).traceback
        except KeyError:
            traceback = "not executed by the documentation build"
        pytest.fail(f"{path.name} failed:\n{traceback}\n{docs_build.stderr[-3000:]}")
    code = [c for c in cache.get_cache_bundle(record.pk).nb.cells if c.cell_type == "code"]
    assert code and all(cell.execution_count for cell in code)
    assert not [o for cell in code for o in cell.outputs if o.output_type == "error"]


def _cdp_session(pages: list[Path], screenshots: Path) -> list[dict]:
    """Open each page in headless Chromium (DevTools protocol over a pipe), wait for its load
    event (images included) and for MathJax, read the title, the first heading, the number of
    images and of those that loaded (decoded, non-zero size) and the number of typeset formulas,
    and save a full-window screenshot NAME.png in `screenshots`."""
    read_fd, chromium_out = os.pipe()   # Chromium writes responses to its fd 4
    chromium_in, write_fd = os.pipe()   # and reads commands from its fd 3
    profile = tempfile.mkdtemp(prefix="rbc-ngs-chromium-")
    args = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
            "--no-first-run", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", f"--user-data-dir={profile}", "--remote-debugging-pipe",
            "--window-size=1280,1600", "about:blank"]

    def child_fds():  # fds 3 and 4 in the child, as --remote-debugging-pipe expects (the
        # copies first: one of the pipe ends may itself be fd 3 or 4)
        fd_in, fd_out = os.dup(chromium_in), os.dup(chromium_out)
        os.dup2(fd_in, 3)
        os.dup2(fd_out, 4)

    proc = subprocess.Popen(args, preexec_fn=child_fds, close_fds=False,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(chromium_in)
    os.close(chromium_out)
    buffer, counter = b"", 0

    def receive():
        nonlocal buffer
        while b"\0" not in buffer:
            chunk = os.read(read_fd, 1 << 16)
            if not chunk:
                raise RuntimeError("Chromium closed the DevTools pipe")
            buffer += chunk
        raw, buffer = buffer.split(b"\0", 1)
        return json.loads(raw)

    def call(method, session=None, *, until_event=None, **params):
        """Send a command; its result (after the event `until_event` of the session, if given)."""
        nonlocal counter
        counter += 1
        message = {"id": counter, "method": method, "params": params}
        if session:
            message["sessionId"] = session
        os.write(write_fd, json.dumps(message).encode() + b"\0")
        result, seen = None, until_event is None
        while result is None or not seen:
            reply = receive()
            if reply.get("id") == counter:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                result = reply["result"]
            elif reply.get("method") == until_event and reply.get("sessionId") == session:
                seen = True
        return result

    probe = """(async () => {
        if (window.MathJax && MathJax.startup) await MathJax.startup.promise;  // typeset
        return {title: document.title,
            heading: (document.querySelector('h1') || {}).textContent || '',
            images: document.images.length,
            loaded: Array.from(document.images)
                .filter(i => i.complete && i.naturalWidth > 0).length,
            math: document.querySelectorAll('mjx-container').length};
    })()"""
    results = []
    try:
        for page in pages:
            target = call("Target.createTarget", url="about:blank")["targetId"]
            session = call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
            call("Page.enable", session)
            call("Page.navigate", session, url=page.as_uri(), until_event="Page.loadEventFired")
            state = call("Runtime.evaluate", session, expression=probe, awaitPromise=True,
                         returnByValue=True)["result"]["value"]
            shot = call("Page.captureScreenshot", session, format="png")["data"]
            (screenshots / f"{page.stem}.png").write_bytes(base64.b64decode(shot))
            call("Target.closeTarget", targetId=target)
            results.append(state)
        call("Browser.close")
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(read_fd)
        os.close(write_fd)
        shutil.rmtree(profile, ignore_errors=True)
    return results


def test_browser_renders_index_and_a_tutorial(docs_build, tmp_path):
    if CHROMIUM is None:
        pytest.skip("Chromium not found: install the Debian package 'chromium' to run the "
                    "browser check of the built documentation")
    assert docs_build.returncode == 0, docs_build.stderr
    tutorial = sorted((HTML / "tutorials").glob("*.html"))[0]
    index, page = _cdp_session([HTML / "index.html", tutorial], tmp_path)
    assert "rbc_ngs" in index["title"] and index["loaded"] >= 1, index
    assert index["loaded"] == index["images"], index
    assert page["heading"].startswith("Tutorial"), page
    assert page["loaded"] >= 1 and page["loaded"] == page["images"], page
    assert page["math"] >= 1, page  # the tutorials' formulas, typeset by the bundled MathJax
    for name in ("index", tutorial.stem):  # a blank page compresses to almost nothing
        assert (tmp_path / f"{name}.png").stat().st_size > 20_000
    shots = os.environ.get("RBC_NGS_SCREENSHOTS")  # keep the screenshots to look at them
    if shots:
        Path(shots).mkdir(parents=True, exist_ok=True)
        for png in tmp_path.glob("*.png"):
            shutil.copy(png, shots)
