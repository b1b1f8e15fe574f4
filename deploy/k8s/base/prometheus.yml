# Prometheus in the Kubernetes base (the ConfigMap prometheus-config, made from this file): the
# pods of its own namespace that say prometheus.io/scrape: "true", scraped at their annotations'
# prometheus.io/port and prometheus.io/path. Every LING pod template has them (a containerPort
# named metrics, LING_METRICS_ADDRESS on it). Its job is the pod's app.kubernetes.io/name
# (translator, knowledge, learner, robot-adapter: the job names deploy/grafana/ling-fleet.json
# uses), its instance the pod's name. Listing pods takes the Role prometheus (prometheus.yaml).
# Upstream's Prometheus reads it: Debian's build (ling/prometheus) has no kubernetes_sd_configs.
global:
  scrape_interval: 15s
  scrape_timeout: 10s
  evaluation_interval: 15s

scrape_configs:
  - job_name: prometheus
    static_configs:
      - targets: ["localhost:9090"]
  - job_name: ling
    kubernetes_sd_configs:
      - role: pod
        namespaces:
          own_namespace: true
    relabel_configs:
      - source_labels: [__meta_kubernetes_pod_annotation_prometheus_io_scrape]
        action: keep
        regex: "true"
      - source_labels: [__meta_kubernetes_pod_annotation_prometheus_io_path]
        regex: (.+)
        target_label: __metrics_path__
      # Discovery gives a target per declared port; each becomes the annotation's port, and
      # targets left alike are one.
      - source_labels: [__address__, __meta_kubernetes_pod_annotation_prometheus_io_port]
        regex: ([^:]+)(?::[0-9]+)?;([0-9]+)
        replacement: $1:$2
        target_label: __address__
      - source_labels: [__meta_kubernetes_pod_label_app_kubernetes_io_name]
        target_label: job
      - source_labels: [__meta_kubernetes_pod_name]
        target_label: instance
