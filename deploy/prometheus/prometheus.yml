# Prometheus for the Compose fleet (deploy/compose.yaml mounts it at /etc/prometheus/prometheus.yml,
# read-only): each LING service's HTTP endpoint, /metrics on the port of its LING_METRICS_ADDRESS,
# dialled by its Compose host name. Under ling_tools.pod every host name is 127.0.0.1 on the
# fleet's one loopback, so the same targets hold there. Jobs are named after the services, as the
# dashboard (deploy/grafana/ling-fleet.json) expects (instance: host:port, kuri-1:9461).
# A short interval, so that a teaching session of a minute shows; the Kubernetes base has its own
# configuration (deploy/k8s/base/prometheus.yml, pods found by their annotations).
global:
  scrape_interval: 5s
  scrape_timeout: 4s
  evaluation_interval: 5s

scrape_configs:
  - job_name: prometheus
    static_configs:
      - targets: ["localhost:9090"]
  - job_name: translator
    static_configs:
      - targets: ["translator:9451"]
  - job_name: knowledge
    static_configs:
      - targets: ["knowledge:9452"]
  - job_name: learner
    static_configs:
      - targets: ["learner:9453"]
  - job_name: robot-adapter
    static_configs:
      - targets: ["kuri-1:9461", "kuri-2:9462"]
