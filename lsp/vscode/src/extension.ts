// The VS Code client of the mis language server: it starts `mis lsp` (or
// `<python> -m mis.interpreter.cli lsp`) from the user's environment and talks LSP to it
// over stdio. All language knowledge is in the server; this file only launches it.

import * as vscode from "vscode";
import {
  LanguageClient,
  LanguageClientOptions,
  ServerOptions,
  TransportKind,
} from "vscode-languageclient/node";

let client: LanguageClient | undefined;

/** The command that starts the server, from the `mis.python` and `mis.path` settings. */
export function serverCommand(config: vscode.WorkspaceConfiguration): { command: string; args: string[] } {
  const python = (config.get<string>("python") ?? "").trim();
  if (python) {
    return { command: python, args: ["-m", "mis.interpreter.cli", "lsp"] };
  }
  const path = (config.get<string>("path") ?? "").trim();
  return { command: path || "mis", args: ["lsp"] };
}

async function start(): Promise<void> {
  const { command, args } = serverCommand(vscode.workspace.getConfiguration("mis"));
  const serverOptions: ServerOptions = { command, args, transport: TransportKind.stdio };
  const clientOptions: LanguageClientOptions = {
    documentSelector: [
      { scheme: "file", language: "mis" },
      { scheme: "untitled", language: "mis" },
    ],
    outputChannelName: "mis",
    initializationOptions: { overrides: vscode.workspace.getConfiguration("mis").get<string[]>("overrides") ?? [] },
    synchronize: { configurationSection: "mis" }, // mis.overrides changes reach the server
  };
  client = new LanguageClient("mis", "mis language server", serverOptions, clientOptions);
  try {
    await client.start();
  } catch (err) {
    client = undefined;
    const choice = await vscode.window.showErrorMessage(
      `mis: could not start the language server with \`${[command, ...args].join(" ")}\` (${err}). ` +
        "Install mis in your environment (`pip install .` in a checkout of mis), or set `mis.path` or `mis.python`.",
      "Open settings",
    );
    if (choice === "Open settings") {
      await vscode.commands.executeCommand("workbench.action.openSettings", "mis.");
    }
  }
}

async function restart(): Promise<void> {
  if (client) {
    await client.stop();
    client = undefined;
  }
  await start();
}

export async function activate(context: vscode.ExtensionContext): Promise<void> {
  context.subscriptions.push(
    vscode.commands.registerCommand("mis.restartServer", restart),
    vscode.workspace.onDidChangeConfiguration(async (event) => {
      if (event.affectsConfiguration("mis.path") || event.affectsConfiguration("mis.python")) {
        await restart();
      }
    }),
  );
  await start();
}

export async function deactivate(): Promise<void> {
  if (client) {
    await client.stop();
  }
}
