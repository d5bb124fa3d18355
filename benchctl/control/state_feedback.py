"""placeholder"""
from typing import Literal
from pydantic import BaseModel
class StateFeedbackConfig(BaseModel):
    kind: Literal["state_feedback"] = "state_feedback"
class StateFeedbackController:
    def __init__(self, cfg, n): raise NotImplementedError
