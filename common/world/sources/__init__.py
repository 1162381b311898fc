"""Where scenes come from: real floor plans (R2V: ``r2v``, ``r2v_parse``, ``r2v_scale``), other
people's houses (ProcTHOR: ``procthor``), the seeded generator (``generator*``) and the seeded
furniture placement that furnishes R2V and generated houses (``placement*``, ``furniture``).
Each turns its input into a :class:`common.world.scene.Scene`; nothing here renders or scores.
"""
