"""The task rollout's and the language-model planner's options, one definition for ``svmpc dubins``,
``svmpc run`` and ``svmpc kuka``.

``--planner-url URL --model NAME [--api-key-env NAME] [--planner-timeout S]``
send ``--command`` to an OpenAI-compatible chat-completions server
(:mod:`svmpc.tasks.chat_completions_client`).  :func:`planner_options` checks
them together (one ConfigError line, before any computation) and
:meth:`PlannerOptions.client` builds the client; :meth:`PlannerOptions.record`
is what the results say about the planner -- the key's variable name and
whether a key was set, never the key (the URL is recorded redacted too).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Optional

import typer

from svmpc.errors import ConfigError

DEFAULT_PLANNER_TIMEOUT = 30.0  # s


def task_timeout_option(panel: Optional[str] = None) -> Any:
    return typer.Option(None, "--timeout", help="Seconds before it gives up (default 30).", rich_help_panel=panel)


def route_option(panel: Optional[str] = None) -> Any:
    return typer.Option(True, "--route/--no-route", help="Plan a route around the obstacles.", rich_help_panel=panel)


def clearance_option(panel: Optional[str] = None) -> Any:
    return typer.Option(0.5, "--clearance", help="Route's clearance from obstacles (m).", rich_help_panel=panel)


def planner_url_option(panel: Optional[str] = None) -> Any:
    return typer.Option(None, "--planner-url", rich_help_panel=panel,
                        help="OpenAI-compatible server: a model turns --command into the task.")


def model_option(panel: Optional[str] = None) -> Any:
    return typer.Option(None, "--model", help="Model name for --planner-url.", rich_help_panel=panel)


def api_key_env_option(panel: Optional[str] = None) -> Any:
    return typer.Option(None, "--api-key-env", help="Variable holding the API key (OPENAI_API_KEY).",
                        rich_help_panel=panel)


def planner_timeout_option(panel: Optional[str] = None) -> Any:
    return typer.Option(DEFAULT_PLANNER_TIMEOUT, "--planner-timeout", rich_help_panel=panel,
                        help="Seconds a planner request may take.")


@dataclass(frozen=True)
class PlannerOptions:
    """Checked planner options (the key itself is read only when the client is built)."""

    url: str
    model: str
    api_key_env: Optional[str]
    timeout: float

    def client(self, schema: Mapping[str, Any]) -> Any:
        """The chat-completions client, sending ``schema`` as its structured output."""
        from svmpc.tasks.chat_completions_client import ChatCompletionsClient, read_api_key

        return ChatCompletionsClient(self.url, self.model, read_api_key(self.api_key_env), timeout=self.timeout,
                                     schema=schema)

    def record(self, client: Any) -> dict[str, Any]:
        """What the results record about the planner (never the key)."""
        return {"url": client.redact(client.url), "model": client.model, "timeout_s": client.timeout,
                "api_key_env": self.api_key_env or "OPENAI_API_KEY (optional)", "api_key_set": client.has_api_key}


def planner_options(planner_url: Optional[str], model: Optional[str], api_key_env: Optional[str],
                    planner_timeout: float, command: Optional[str]) -> Optional[PlannerOptions]:
    """The checked options, or None without ``--planner-url`` (then ``--model``/``--api-key-env`` are errors)."""
    from svmpc.tasks.chat_completions_client import (check_model_name, check_planner_timeout, check_planner_url,
                                                     read_api_key)

    if planner_url is None:
        if model is not None or api_key_env is not None:
            raise ConfigError("--model and --api-key-env need --planner-url URL")
        return None
    check_planner_url(planner_url)
    if model is None:
        raise ConfigError("--planner-url needs --model NAME (the model the server serves)")
    check_model_name(model)
    check_planner_timeout(planner_timeout)
    read_api_key(api_key_env)  # a named variable must be set: refused now, not after the value is loaded
    if command is None:
        raise ConfigError("--planner-url needs --command TEXT (a task file needs no planner)")
    return PlannerOptions(planner_url, model, api_key_env, float(planner_timeout))
