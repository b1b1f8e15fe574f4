# The Zenoh router every service connects to (tls/zenohd:7447): mutual TLS with the Certificate
# router (certificates.yaml, its names router and zenohd) and access control by certificate name
# (router.json5, made by `make docs`). One router is a single point of failure: production runs
# a mesh of routers (deploy/README.md).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: zenohd
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: zenohd
  template:
    metadata:
      labels:
        app.kubernetes.io/name: zenohd
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 65534
        runAsGroup: 65534
        fsGroup: 65534
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: zenohd
          # Eclipse's router (a registry is reachable from a cluster). Where none is, ling/zenohd
          # (deploy/docker/Dockerfile, SERVICE=zenohd: the same router on eclipse-zenoh's wheel,
          # python -m ling.router, the same -c) takes its place through an overlay's images:.
          image: eclipse/zenoh:1.10.2
          args: ["-c", "/etc/zenoh/config/router.json5"]
          ports:
            - name: zenoh
              containerPort: 7447
          volumeMounts:
            - name: config
              mountPath: /etc/zenoh/config
              readOnly: true
            - name: tls
              mountPath: /etc/zenoh/pki
              readOnly: true
          # TCP only: the TLS handshake needs a client certificate; the services' probes, which
          # join the bus through the router, check the rest.
          readinessProbe:
            tcpSocket:
              port: zenoh
            periodSeconds: 5
          livenessProbe:
            tcpSocket:
              port: zenoh
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests:
              cpu: 100m
              memory: 64Mi
            limits:
              cpu: "1"
              memory: 256Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
      volumes:
        - name: config
          configMap:
            name: zenohd-config
        # The files where router.json5 expects them: /etc/zenoh/pki/{ca.crt,router.crt,router.key}.
        - name: tls
          secret:
            secretName: router-tls
            defaultMode: 0440
            items:
              - key: ca.crt
                path: ca.crt
              - key: tls.crt
                path: router.crt
              - key: tls.key
                path: router.key
---
apiVersion: v1
kind: Service
metadata:
  name: zenohd
spec:
  selector:
    app.kubernetes.io/name: zenohd
  ports:
    - name: zenoh
      port: 7447
      targetPort: zenoh
