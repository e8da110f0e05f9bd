"""The Panda's tests share one environment (compiling the scene takes a while)."""

import pytest

from stlopt.tasks import paper_task


@pytest.fixture(scope="module")
def task():
    return paper_task()


@pytest.fixture(scope="module")
def env(task):
    return task.make_env("panda")
