# The Zenoh router every service connects to (tcp/zenohd:7447). One router is a single point of
# failure: production runs a mesh of routers (deploy/README.md).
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
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: zenohd
          image: eclipse/zenoh:1.10.2
          args: ["-c", "/etc/zenoh/router.json5"]
          ports:
            - name: zenoh
              containerPort: 7447
          volumeMounts:
            - name: config
              mountPath: /etc/zenoh
              readOnly: true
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
