"""Request dependencies as ``Annotated`` aliases over ``app.state``."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from service.jobs.planning import JobPlanner
from service.jobs.runner import JobRunner
from service.jobs.store import JobStore
from service.settings import Settings


def _store(request: Request) -> JobStore:
    return request.app.state.store


def _runner(request: Request) -> JobRunner:
    return request.app.state.runner


def _planner(request: Request) -> JobPlanner:
    return request.app.state.planner


def _settings(request: Request) -> Settings:
    return request.app.state.settings


StoreDep = Annotated[JobStore, Depends(_store)]
RunnerDep = Annotated[JobRunner, Depends(_runner)]
PlannerDep = Annotated[JobPlanner, Depends(_planner)]
SettingsDep = Annotated[Settings, Depends(_settings)]
