"""Teaching controllers: one per way of changing a skill (demonstrations, the c-keyframe editor).

Each is a pure function from its state and an event to the new state and what to log; the
runner (study.session.phases) applies the result, logs it and learns the skill.
"""
