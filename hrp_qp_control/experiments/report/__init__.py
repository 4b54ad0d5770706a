"""The paper's comparison and the robustness sweep: run matrix and executors (`runs`), figures
(`figures`) and the Markdown report (`report_md`)."""
