"""The interactive API docs in a real headless browser (Debian's chromium, driven by its
chromedriver through Selenium): Swagger UI renders from the package's own files with every other
host unreachable, and "Try it out" on ``POST /v1/jobs``, authorised with an API key, submits the
schema's example as it is and gets 202.

``make test`` installs chromium and chromium-driver (``make system-packages``); where they are
missing anyway, the test is skipped with the reason."""

import shutil

import httpx
import pytest

from app.scenario.models import Scenario
from tests.service import create_key, start_server, stop_server

pytestmark = pytest.mark.browser

CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(not (CHROMIUM and CHROMEDRIVER),
                                reason="Debian's chromium and chromium-driver are not installed")


@pytest.fixture
def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for argument in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1400,2400",
                     # Every name but loopback fails to resolve: a page that needs a CDN stays blank.
                     "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1"):
        options.add_argument(argument)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    yield driver
    driver.quit()


@pytest.fixture
def server(tmp_path):
    url = f"sqlite:///{tmp_path / 'bench.db'}"
    key = create_key(url, "browser", team="lab")
    proc, base = start_server(url, "--workers", "1")
    yield base, key
    stop_server(proc)


def test_swagger_ui_renders_offline_and_try_it_out_submits_a_job(browser, server):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions as ready
    from selenium.webdriver.support.ui import WebDriverWait

    base, key = server
    wait = WebDriverWait(browser, 60)
    browser.get(f"{base}/docs")
    submit = wait.until(ready.presence_of_element_located(
        (By.CSS_SELECTOR, '.opblock-post:has([data-path="/v1/jobs"])')))
    assert "Virtual bearing test bench" in browser.find_element(By.CSS_SELECTOR, ".info .title").text

    # Authorise with the key, as a user does: the lock button, the bearer field, "Authorize".
    browser.find_element(By.CSS_SELECTOR, ".auth-wrapper button.authorize").click()
    field = wait.until(ready.visibility_of_element_located((By.CSS_SELECTOR, ".modal-ux input")))
    field.send_keys(key)
    browser.find_element(By.CSS_SELECTOR, ".modal-ux .auth-btn-wrapper button.authorize").click()
    wait.until(ready.element_to_be_clickable((By.CSS_SELECTOR, ".modal-ux button.btn-done"))).click()

    submit.find_element(By.CSS_SELECTOR, ".opblock-summary").click()
    wait.until(lambda _: submit.find_element(By.CSS_SELECTOR, "button.try-out__btn")).click()
    body = wait.until(lambda _: submit.find_element(By.CSS_SELECTOR, "textarea.body-param__text"))
    assert '"scenario"' in body.get_attribute("value")  # the example, as the schema gives it
    submit.find_element(By.CSS_SELECTOR, "button.execute").click()
    status = wait.until(lambda _: submit.find_element(
        By.CSS_SELECTOR, ".live-responses-table tbody .response-col_status").text.strip())
    assert status.startswith("202"), status

    example = httpx.get(f"{base}/openapi.json", timeout=60).json()["paths"]["/v1/jobs"]["post"]["requestBody"][
        "content"]["application/json"]["example"]
    jobs = httpx.get(f"{base}/v1/jobs", headers={"Authorization": f"Bearer {key}"}, timeout=60).json()["jobs"]
    assert [job["scenario_hash"] for job in jobs] == [Scenario.model_validate(example["scenario"]).content_hash()]
