"""Studies built on the training (``rl``) and the workbench (``sysid``): the paper's experiments
(``experiments``, ``units``, ``jobs``, ``budget``), closing the loop from a plant rollout to a retrained
policy (``closed_loop``) and the results report (``results_report``)."""
